"""Studies on the desk (`spherepilot-sim compare|ablate|robustness|fractional`): the four
controllers compared, the ablations, the robustness samples and sweep, the fractional-order
study, and their tables (improvement against the paper's Table 5) and plots."""
