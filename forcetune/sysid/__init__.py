"""System identification from logged multisine tests (inner-loop delay, structure, k_LC)."""
