"""The keyed small-world draws ``η ∈ (0, 1]``, bit for bit those of ``nest_hypergraph::eta``.

``EtaKey.from_name(seed, sample_id).draws(n)`` reproduces the Rust ``EtaKey`` exactly:

- ChaCha8 as ``rand_chacha::ChaCha8Rng`` (0.9) computes it: the 32-byte key is the 64-bit
  ``seed`` little-endian in its first 8 bytes, the rest zero (``from_seed``); the state is
  ``constants | key (8 words) | block counter (2 words, 64 bit) | stream (2 words, 64 bit)``,
  ``set_stream(stream)`` sets the last two words, ``set_word_pos(i)`` starts at block
  ``i // 16``, word ``i % 16``, and every output block is the 16 little-endian words of
  ``state + 4 double rounds(state)``;
- the stream of a textual id is the 64-bit FNV-1a hash of its UTF-8 bytes;
- a word ``u`` becomes ``η = ((u >> 8) + 1) / 2^24`` (exact in ``f32``).

Draw ``i · s + j`` is ``η_ij`` of a sample's ``[n, s]`` matrix (``crate::forming`` in Rust).
Everything is vectorised with numpy over blocks (and over samples in :func:`eta_matrix`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

__all__ = ["EtaKey", "chacha8_blocks", "eta_matrix", "fnv1a64", "word_to_eta"]

_CONSTANTS = np.array([0x61707865, 0x3320646E, 0x79622D32, 0x6B206574], dtype=np.uint32)
_FNV_OFFSET = 0xCBF29CE484222325
_FNV_PRIME = 0x00000100000001B3
_MASK64 = (1 << 64) - 1


@lru_cache(maxsize=65536)
def fnv1a64(text: str) -> int:
    """64-bit FNV-1a of the UTF-8 bytes of ``text`` (``EtaKey::from_name``'s stream; memoised,
    a pure function of the id)."""
    h = _FNV_OFFSET
    for b in text.encode("utf-8"):
        h = ((h ^ b) * _FNV_PRIME) & _MASK64
    return h


def _rotl(x: np.ndarray, r: int) -> np.ndarray:
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def _quarter(s: list[np.ndarray], a: int, b: int, c: int, d: int) -> None:
    s[a] += s[b]
    s[d] = _rotl(s[d] ^ s[a], 16)
    s[c] += s[d]
    s[b] = _rotl(s[b] ^ s[c], 12)
    s[a] += s[b]
    s[d] = _rotl(s[d] ^ s[a], 8)
    s[c] += s[d]
    s[b] = _rotl(s[b] ^ s[c], 7)


def chacha8_blocks(
    seeds: np.ndarray, streams: np.ndarray, blocks: np.ndarray
) -> np.ndarray:
    """ChaCha8 keystream blocks, one per row of the (broadcast) inputs.

    Args:
        seeds: ``uint64 [R]`` the 64-bit seeds (key bytes 0..8, little-endian; the rest 0).
        streams: ``uint64 [R]`` the 64-bit stream (nonce) ids.
        blocks: ``uint64 [R]`` the 64-bit block counters.

    Returns:
        ``uint32 [R, 16]``: the output words of each block in order.
    """
    seeds, streams, blocks = np.broadcast_arrays(
        np.asarray(seeds, dtype=np.uint64),
        np.asarray(streams, dtype=np.uint64),
        np.asarray(blocks, dtype=np.uint64),
    )
    rows = seeds.shape[0]
    lo = np.uint64(0xFFFFFFFF)
    init = np.zeros((16, rows), dtype=np.uint32)
    init[0:4] = _CONSTANTS[:, None]
    init[4] = (seeds & lo).astype(np.uint32)
    init[5] = (seeds >> np.uint64(32)).astype(np.uint32)
    init[12] = (blocks & lo).astype(np.uint32)
    init[13] = (blocks >> np.uint64(32)).astype(np.uint32)
    init[14] = (streams & lo).astype(np.uint32)
    init[15] = (streams >> np.uint64(32)).astype(np.uint32)
    s = [init[i].copy() for i in range(16)]
    with np.errstate(over="ignore"):
        for _ in range(4):  # 8 rounds = 4 double rounds
            _quarter(s, 0, 4, 8, 12)
            _quarter(s, 1, 5, 9, 13)
            _quarter(s, 2, 6, 10, 14)
            _quarter(s, 3, 7, 11, 15)
            _quarter(s, 0, 5, 10, 15)
            _quarter(s, 1, 6, 11, 12)
            _quarter(s, 2, 7, 8, 13)
            _quarter(s, 3, 4, 9, 14)
        out = np.stack(s, axis=1) + init.T
    return out


def word_to_eta(words: np.ndarray) -> np.ndarray:
    """``((u >> 8) + 1) / 2^24`` as ``float32`` in ``(0, 1]`` (``word_to_eta`` in eta.rs)."""
    w = np.asarray(words, dtype=np.uint32)
    return ((w >> np.uint32(8)) + np.uint32(1)).astype(np.float32) * np.float32(1.0 / 16777216.0)


def _words(seed: np.ndarray, stream: np.ndarray, start: int, length: int) -> np.ndarray:
    """``uint32 [R, length]``: words ``start .. start + length`` of each ``(seed, stream)``."""
    r = seed.shape[0]
    if length == 0:
        return np.zeros((r, 0), dtype=np.uint32)
    first = start // 16
    last = (start + length - 1) // 16
    nb = last - first + 1
    blocks = np.arange(first, last + 1, dtype=np.uint64)[None, :].repeat(r, 0).reshape(-1)
    words = chacha8_blocks(seed.repeat(nb), stream.repeat(nb), blocks).reshape(r, nb * 16)
    off = start - first * 16
    return words[:, off : off + length]


@dataclass(frozen=True)
class EtaKey:
    """The key of one scene's draws: the global ``seed`` and the scene's ``stream`` id."""

    seed: int
    stream: int

    @classmethod
    def from_name(cls, seed: int, scene: str) -> "EtaKey":
        """A key from a seed and a textual scene id (stream = FNV-1a 64 of its bytes)."""
        return cls(int(seed) & _MASK64, fnv1a64(scene))

    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return (
            np.array([self.seed & _MASK64], dtype=np.uint64),
            np.array([self.stream & _MASK64], dtype=np.uint64),
        )

    def eta(self, index: int) -> float:
        """The draw at word position ``index`` (a Python float holding the f32 value)."""
        return float(self.fill(index, 1)[0])

    def fill(self, start: int, length: int) -> np.ndarray:
        """``float32 [length]``: the draws ``start, start + 1, ...``."""
        seed, stream = self._arrays()
        return word_to_eta(_words(seed, stream, int(start), int(length))[0])

    def draws(self, length: int) -> np.ndarray:
        """``float32 [length]``: the draws from position 0, e.g. the ``[n, s]`` matrix ``η``."""
        return self.fill(0, length)


def eta_matrix(seed: int, sample_ids: Sequence[str], n: int, s: int) -> np.ndarray:
    """``float32 [B, n, s]``: each sample's ``η`` (``EtaKey.from_name(seed, id).draws(n s)``).

    One vectorised ChaCha8 evaluation for the whole batch.
    """
    b = len(sample_ids)
    seeds = np.full(b, int(seed) & _MASK64, dtype=np.uint64)
    streams = np.array([fnv1a64(i) for i in sample_ids], dtype=np.uint64).reshape(b)
    return word_to_eta(_words(seeds, streams, 0, n * s)).reshape(b, n, s)
