"""explog: the composition root. The CLI wires explorer -> recorder -> analysis."""
