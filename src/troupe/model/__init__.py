"""PDVAE: the phase-conditioned dance VAE (encoder, conditional prior, decoder, losses)."""
