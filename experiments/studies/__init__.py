"""Studies beyond the paper (MODEL.md §7): gating ablation, cluttered terrain, noisy vision."""
