"""Named starting points: the calibrated defaults, and the paper's literal constants."""

from __future__ import annotations

from elegant_mj.config.schema import Config


def paper_preset() -> Config:
    """The paper's literal constants (Appendix), where they can be applied at all."""
    cfg = Config(preset="paper")
    cfg.model.tau_flex = 5.0
    cfg.model.timestep = 0.01
    cfg.controller.bl_min = 0.3
    cfg.controller.bl_max = 0.3
    cfg.controller.learning_rate = 0.0005
    cfg.controller.epsilon = 0.1
    cfg.controller.trace_source = "synapse"
    return cfg


PRESETS = {"default": Config, "paper": paper_preset}
