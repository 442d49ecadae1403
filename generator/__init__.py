"""bclss generator: offline symbolic derivation of the BCLSS tables."""
