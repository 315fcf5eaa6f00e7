"""Presentation: the paper's figures and the reports, from tables already computed.

Modules: ``plots`` (F1-F10, X1 and the audit figures), ``report`` (the replication report's
data and its Markdown rendering), ``answer`` (the answer per world, the statistics tables and
the README's answer block as text, from the report's JSON). Never runs a grid; imports
``aamrepro.analysis``, ``aamrepro.evaluation``'s table contract, ``aamrepro.sim``'s constants
and the top level.
"""
