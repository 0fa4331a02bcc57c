"""The design: what to synthesise for a model, parsed and validated at load (see docs/design-file.md)."""

from usmc.synth.design.loader import Design, builtin_designs, design_from_dict, load_design

__all__ = ["Design", "builtin_designs", "design_from_dict", "load_design"]
