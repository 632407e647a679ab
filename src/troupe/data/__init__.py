"""Real data in: readers of the dataset layouts troupe trains on (AIOZ-GDance :mod:`troupe.data.gdance`,
AIST++ / AIST-M :mod:`troupe.data.aistpp`, any of them :mod:`troupe.data.datasets`), BVH motion
capture (:mod:`troupe.data.bvh`, :mod:`troupe.data.retargeting`), pickles read safely
(:mod:`troupe.data.safe_pickle`) and the fixed-length training windows (:mod:`troupe.data.windows`).

May import: the top-level modules and :mod:`troupe.music`.
"""
