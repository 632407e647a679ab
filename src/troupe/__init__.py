"""troupe: music to 3D group dance for any number of dancers (PDVAE)."""

__version__ = "0.1.0"
