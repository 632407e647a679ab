"""The dancers' colours: one place for the video, the browser viewer and the glTF meshes.

:data:`DANCER_COLORS` is matplotlib's ``tab10`` (the first ten, as before) followed by 22
colours picked greedily in CIE Lab, each the candidate (lightness 38-78, chroma 30-85) farthest
from every colour already chosen and from the scene's sky, floor and outline. Any two of the 32
differ by a CIE76 delta E of at least 27 (tab10's purple and pink are the closest pair), so
32 dancers are told apart by colour alone; dancer ``i`` has colour ``i % 32``, and
``troupe render --numbers`` tells larger groups apart.
"""

from __future__ import annotations

import numpy as np

#: sRGB hex colours, dancer i taking entry i % len(DANCER_COLORS).
DANCER_COLORS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf", "#5c6614", "#ff007a", "#00d6a3", "#ebad66", "#005ceb", "#a300a3",
    "#007052", "#ff8585", "#a3c27a", "#994700", "#b8b8f5", "#a3295c", "#b870ff", "#298fff",
    "#f5ad00", "#ff3db8", "#85cc1f", "#52c2ff", "#eba3c2", "#a3850a", "#a33333", "#85527a",
)


def dancer_rgb(n: int) -> np.ndarray:
    """sRGB colours (n, 3) in 0..1 of dancers 0..n-1 (cycling through :data:`DANCER_COLORS`)."""
    table = np.array([[int(h[k:k + 2], 16) for k in (1, 3, 5)] for h in DANCER_COLORS], np.float64) / 255.0
    return table[np.arange(n) % len(table)]


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """sRGB components (0..1) -> linear light, as glTF's ``baseColorFactor`` wants them."""
    rgb = np.asarray(rgb, np.float64)
    return np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)


#: How the limbs of one dancer are shaded: right limbs darker, left limbs lighter than its colour.
RIGHT_DARKER, LEFT_LIGHTER = 0.75, 0.3


def limb_shades(rgb: np.ndarray) -> np.ndarray:
    """Colours (..., 3) -> (..., 3, 3): the right, centre and left limbs' shades of each."""
    rgb = np.asarray(rgb, np.float64)
    return np.stack((rgb * RIGHT_DARKER, rgb, rgb + (1 - rgb) * LEFT_LIGHTER), axis=-2)
