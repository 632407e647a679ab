"""PDVAE: the composition of music embedding, posterior, conditional prior and decoder.

Training: motion and music -> q(z | x, a) and p(z | a) -> z ~ q -> periodic curve ->
decoder -> reconstruction. Inference: p(z | a) once per track, then one sample of z
per dancer, decoded in batches (see :meth:`PDVAE.sample`).

The model works on *canonical* local motion: each dancer's root path starts at the
floor origin (x = z = 0 at the window's first frame); placing dancers in the world
is the global motion predictor's job. Normalisers for motion and music are buffers,
so they travel in the state dict.
Legend: ``b`` tracks, ``m`` dancers, ``t`` frames, ``d`` phase channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from troupe.config import ModelConfig
from troupe.model.decoder import Decoder
from troupe.model.encoder import Encoder
from troupe.model.global_motion import GlobalMotionPredictor, root_bounce, training_neighbours
from troupe.model.layers import MusicEmbedding
from troupe.model.phase import PhaseParams, periodic_curve, phase_features
from troupe.model.prior import Prior
from troupe.motion import MotionLayout, Normalizer
from troupe.music.audio import FEATURE_SLICES


@dataclass
class PDVAEOutput:
    """``recon`` and ``target``: normalised canonical motion (b, m, t, motion_dim); phase params (b, m, d)
    for ``posterior`` and ``z``, (b, d) for ``prior``; the global predictor's ``root_velocity``
    (b, m, t, 2) m/s and ``root_height`` (b, m, t) m, and the true ``root_path`` relative to each
    dancer's start (b, m, t, 2) with ``root_y`` (b, m, t)."""

    recon: torch.Tensor
    target: torch.Tensor
    posterior: PhaseParams
    prior: PhaseParams
    z: PhaseParams
    root_velocity: torch.Tensor
    root_height: torch.Tensor
    root_path: torch.Tensor
    root_y: torch.Tensor


def canonicalize(motion: torch.Tensor, layout: MotionLayout) -> torch.Tensor:
    """Raw frames (..., t, d) with each root path moved to start at x = z = 0. Returns a new tensor."""
    root = layout.slices["root_trans"]
    out = motion.clone()
    start = motion[..., :1, root.start:root.stop].clone()
    start[..., 1] = 0.0  # keep the height
    out[..., root.start:root.stop] = motion[..., root.start:root.stop] - start
    return out


#: The model's trainable parts, by attribute name (``optim.train_only`` picks among them, or modules inside
#: them by dotted path, e.g. ``decoder.head``).
PARTS: tuple[str, ...] = ("music", "encoder", "prior", "decoder", "global_motion")


def check_parts(names: tuple[str, ...]) -> None:
    """Raise ValueError naming any of ``names`` that is neither one of :data:`PARTS` nor a dotted path
    starting with one (whether the path exists is checked by :meth:`PDVAE.parts_parameters`)."""
    unknown = sorted(n for n in set(names) if n.split(".")[0] not in PARTS)
    if unknown:
        raise ValueError(f"no model part {', '.join(map(repr, unknown))}; the parts are {', '.join(PARTS)}")


class PDVAE(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.layout = MotionLayout(fps=cfg.fps)
        if self.layout.dim != cfg.motion_dim:
            raise ValueError(f"config motion_dim {cfg.motion_dim} does not match the layout's {self.layout.dim}")
        self.motion_norm = Normalizer(cfg.motion_dim)
        self.music_norm = Normalizer(cfg.music_dim)
        self.music = MusicEmbedding(cfg.music_dim, cfg.width, cfg.dropout, beat_phase=cfg.beat_phase)
        self.encoder = Encoder(cfg)
        self.prior = Prior(cfg)
        self.decoder = Decoder(cfg)
        self.global_motion = GlobalMotionPredictor(cfg)

    def parts_parameters(self, names: tuple[str, ...] = ()) -> list[nn.Parameter]:
        """The parameters of the named parts (:data:`PARTS`; empty: every parameter). Unknown
        names raise ValueError."""
        check_parts(names)
        if not names:
            return list(self.parameters())
        out, seen = [], set()
        for name in names:
            try:
                module = self.get_submodule(name)
            except AttributeError:
                raise ValueError(f"no model part {name!r} in this model") from None
            for p in module.parameters():
                if id(p) not in seen:
                    seen.add(id(p))
                    out.append(p)
        return out

    def embed_music(self, music: torch.Tensor) -> torch.Tensor:
        """Raw music features (b, t, f) -> embeddings (b, t, c)."""
        beats = music[..., FEATURE_SLICES["beats"].start] if self.cfg.beat_phase else None
        return self.music(self.music_norm.normalize(music), beats)

    def curve(self, z: PhaseParams, frames: int | torch.Tensor) -> torch.Tensor:
        """The decoder's input for phase params z: (..., t, d), or (..., t, 2d) with quadrature."""
        return periodic_curve(z, frames, quadrature=self.cfg.quadrature)

    def forward(self, motion: torch.Tensor, music: torch.Tensor, generator: torch.Generator | None = None,
                mask: torch.Tensor | None = None, global_from_recon: float = 0.0) -> PDVAEOutput:
        """Raw motion (b, m, t, motion_dim) and raw music (b, t, f) -> :class:`PDVAEOutput`.

        ``global_from_recon`` (0..1) is the chance, drawn per dancer, that the global motion
        predictor reads the decoder's reconstruction (detached, so the global terms do not train the
        decoder) instead of the true local motion, as generation feeds it the decoder's output;
        those dancers' ``root_height`` is the predictor's plus the reconstruction's
        :func:`~troupe.model.global_motion.root_bounce`, the height generation composes (the
        ``loss.global_from_recon`` setting).

        ``mask`` (b, m) marks real dancers (all by default); padded slots are processed like
        the others (losses mask them out) but are never anyone's neighbour.
        """
        t = motion.shape[-2]
        if t != self.cfg.window or music.shape[-2] != t:
            raise ValueError(f"expected windows of {self.cfg.window} frames, got motion {t} and music {music.shape[-2]}")
        target = self.motion_norm.normalize(canonicalize(motion, self.layout))
        emb = self.embed_music(music)
        posterior = self.encoder(target, emb)
        prior = self.prior(emb)
        z = posterior.sample(generator) if self.training else posterior.sample(generator, scale=0.0)
        music_kv = self.decoder.music_kv(emb)
        recon = self.decoder(self.curve(z, t), music_kv)
        # global motion from the true local motion (teacher forcing; or, with global_from_recon,
        # the decoder's) and the true paths of the neighbours a dancer would see at generation time
        root_slice = self.layout.slices["root_trans"]
        root = motion[..., root_slice]
        root_xz = root[..., [0, 2]]
        mask = torch.ones(motion.shape[:2], dtype=torch.bool, device=motion.device) if mask is None else mask
        nb, nb_ok = training_neighbours(root_xz, mask, self.cfg.neighbours, generator)
        phase = phase_features(z, torch.arange(t, device=motion.device)).detach()
        local, bounce = target, 0.0
        if global_from_recon > 0:
            fed = recon.detach()
            from_recon = torch.rand(motion.shape[:2], generator=generator).to(motion.device) < global_from_recon
            local = torch.where(from_recon[..., None, None], fed, target)
            bounce = torch.where(from_recon[..., None], self._decoded_bounce(fed), 0.0)
        velocity, height = self.global_motion(local, phase, nb, nb_ok)
        height = height + bounce
        return PDVAEOutput(recon=recon, target=target, posterior=posterior, prior=prior, z=z,
                           root_velocity=velocity, root_height=height,
                           root_path=root_xz - root_xz[..., :1, :], root_y=root[..., 1])

    def _decoded_bounce(self, decoded: torch.Tensor) -> torch.Tensor:
        """The bounce (b, m, t) m generation adds to the predictor's height: :func:`root_bounce` of a
        decoding's root height. ``decoded``: normalised canonical motion (b, m, t, motion_dim)."""
        height = self.motion_norm.denormalize(decoded)[..., self.layout.slices["root_trans"]][..., 1]
        return root_bounce(height, self.cfg.fps)

    @torch.no_grad()
    def prior_for(self, music: torch.Tensor) -> tuple[PhaseParams, list]:
        """The per-track work: p(z | music) (b, d) and the decoder's music keys/values. Raw music (b, t, f)."""
        emb = self.embed_music(music)
        return self.prior(emb), self.decoder.music_kv(emb)

    @torch.no_grad()
    def decode(self, z: PhaseParams, music_kv: list, frames: int | torch.Tensor | None = None) -> torch.Tensor:
        """Phase params (b, m, d) -> raw canonical motion (b, m, t, motion_dim)."""
        curve = self.curve(z, self.cfg.window if frames is None else frames)
        return self.motion_norm.denormalize(self.decoder(curve, music_kv))

    @torch.no_grad()
    def sample(self, music: torch.Tensor, num_dancers: int, generator: torch.Generator | None = None,
               scale: float = 1.0, batch: int = 64) -> torch.Tensor:
        """Sample ``num_dancers`` from the prior for raw music windows (b, t, f).

        The prior and the music keys/values run once per window; dancers are decoded in
        batches of at most ``batch`` so memory stays flat as the count grows.
        Returns raw canonical motion (b, num_dancers, t, motion_dim).
        """
        prior, kv = self.prior_for(music)
        z = prior.per_dancer(num_dancers).sample(generator, scale=scale)
        parts = [self.decode(z.index((slice(None), slice(i, i + batch))), kv) for i in range(0, num_dancers, batch)]
        return torch.cat(parts, dim=1)

