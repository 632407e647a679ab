"""PDVAE, the phase-conditioned dance VAE: encoder, conditional prior, decoder, the global motion
predictor and the losses. The model knows no files, no command line and no training loop.

May import: the top-level modules, :mod:`troupe.music` (the feature layout) and :mod:`troupe.metrics`
(the kinetic statistics its energy loss matches).
"""
