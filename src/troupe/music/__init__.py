"""Music in: the per-frame music features the model reads (:mod:`troupe.music.audio`), the beat
tracker every stage aligns to (:mod:`troupe.music.beat_tracker`) and the content-hashed feature
cache (:mod:`troupe.music.feature_cache`).

May import: the top-level modules only.
"""
