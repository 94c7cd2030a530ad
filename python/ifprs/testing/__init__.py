"""Testing helpers shipped with ifprs: hypothesis strategies for scenes and
engine inputs (:mod:`ifprs.testing.strategies`). Requires ``hypothesis``."""
