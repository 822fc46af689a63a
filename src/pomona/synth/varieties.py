"""Fruit variety presets: sizes from the seeds, colours, stems and leaves.

Sizes. 000 Table 2 gives, for ten fruits of each of six citrus varieties, the mean polar diameter
Dp, equatorial diameter De and shape coefficient ρ = Dp/De with the distance from the mean to the
largest (+) and smallest (−) sample. We draw De and ρ each from a *split normal* whose upper and
lower standard deviations are half of those distances, clipped to [mean − minus, mean + plus], and
set Dp = ρ·De clipped to its own range. This keeps Dp and De correlated as in the table (e.g. the
Gannan navel orange's ρ varies by only −0.003…+0.001). 003 §3 gives the pomegranate caliper
statistics as mean ± SD (De 89.1 ± 8.5 mm, Dp 78.9 ± 8.8 mm); apple is not in the seeds (typical
dessert apple, De 70–80 mm, ρ ≈ 0.9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pomona.errors import InputError
from pomona.synth.scene import Vec3

__all__ = ["CITRUS_VARIETIES", "VARIETIES", "Variety", "draw_diameters_mm", "get_variety"]


@dataclass(frozen=True, slots=True)
class Variety:
    """A fruit variety: size distribution, peel appearance, stem and leaf geometry.

    Args:
        name: preset key.
        title: name as printed in the source.
        de_mm, dp_mm, rho: (mean, plus, minus) of the equatorial diameter, polar diameter and
            ρ = Dp/De; ``plus``/``minus`` are the distances from the mean to the extreme samples
            (000 Table 2) or, when ``spread_is_sd``, one standard deviation (003).
        spread_is_sd: the spreads are standard deviations (normal, clipped at ±2.5 SD).
        albedo_rgb, albedo_alt_rgb: linear peel reflectance and its secondary colour.
        alt_fraction: how much of the peel shows the secondary colour (0–1).
        peel_bump: amplitude of the fine peel texture (oil glands, lenticels).
        specular, shininess: peel gloss.
        albedo_ir: NIR reflectance of the peel.
        stem_radius_mm, stem_length_mm: (min, max) of the peduncle.
        leaf_length_mm, leaf_width_mm: (min, max) of the blades; leaf_shape: outline exponent γ.
        leaf_rgb, leaf_back_rgb: linear reflectance of the upper and lower leaf sides.
        source: where the numbers come from.
    """

    name: str
    title: str
    de_mm: tuple[float, float, float]
    dp_mm: tuple[float, float, float]
    rho: tuple[float, float, float]
    albedo_rgb: Vec3
    albedo_alt_rgb: Vec3
    spread_is_sd: bool = False
    alt_fraction: float = 0.3
    peel_bump: float = 0.06
    specular: float = 0.22
    shininess: float = 40.0
    albedo_ir: float = 0.70
    stem_radius_mm: tuple[float, float] = (1.4, 2.2)
    stem_length_mm: tuple[float, float] = (12.0, 35.0)
    leaf_length_mm: tuple[float, float] = (60.0, 100.0)
    leaf_width_mm: tuple[float, float] = (30.0, 50.0)
    leaf_shape: tuple[float, float] = (0.6, 0.8)
    leaf_rgb: Vec3 = (0.030, 0.085, 0.018)
    leaf_back_rgb: Vec3 = (0.095, 0.16, 0.045)
    source: str = ""

    @property
    def is_citrus(self) -> bool:
        return self.name in CITRUS_VARIETIES


def _t2(
    name: str,
    title: str,
    dp: tuple[float, float, float],
    de: tuple[float, float, float],
    rho: tuple[float, float, float],
    albedo: Vec3,
    alt: Vec3,
    **kw: object,
) -> Variety:
    return Variety(
        name=name,
        title=title,
        de_mm=de,
        dp_mm=dp,
        rho=rho,
        albedo_rgb=albedo,
        albedo_alt_rgb=alt,
        source="000 Table 2 (10 fruits, caliper 0.1 mm)",
        **kw,  # type: ignore[arg-type]
    )


# 000 Table 2: Dp, De (mm) and ρ as mean (+plus, −minus).
CITRUS_VARIETIES: tuple[str, ...] = (
    "jiangxinzhou-tangerine",
    "yunnan-sugar-orange",
    "sichuan-orange",
    "yongchun-ponkan",
    "gannan-navel-orange",
    "egyptian-orange",
)

VARIETIES: dict[str, Variety] = {
    v.name: v
    for v in (
        _t2(
            "jiangxinzhou-tangerine",
            "Jiangxinzhou tangerine",
            (43.2, 10.5, 9.9),
            (55.0, 6.2, 5.9),
            (0.785, 0.092, 0.107),
            (0.70, 0.20, 0.015),
            (0.62, 0.30, 0.03),
            stem_radius_mm=(1.2, 1.8),
            leaf_length_mm=(55.0, 85.0),
            leaf_width_mm=(25.0, 40.0),
        ),
        _t2(
            "yunnan-sugar-orange",
            "Yunnan (crystal) sugar orange",
            (49.9, 2.2, 3.1),
            (54.3, 0.8, 1.7),
            (0.919, 0.027, 0.029),
            (0.74, 0.32, 0.025),
            (0.70, 0.42, 0.05),
        ),
        _t2(
            "sichuan-orange",
            "Sichuan (ugly) orange",
            (55.0, 4.3, 2.2),
            (68.7, 2.9, 2.5),
            (0.802, 0.026, 0.004),
            (0.76, 0.34, 0.025),
            (0.70, 0.40, 0.05),
            peel_bump=0.10,
        ),
        _t2(
            "yongchun-ponkan",
            "Yongchun ponkan",
            (58.6, 7.9, 7.5),
            (75.0, 3.8, 6.1),
            (0.781, 0.063, 0.050),
            (0.78, 0.28, 0.015),
            (0.72, 0.36, 0.03),
            peel_bump=0.08,
        ),
        _t2(
            "gannan-navel-orange",
            "Gannan navel orange",
            (66.9, 2.5, 2.8),
            (71.4, 2.9, 3.0),
            (0.937, 0.001, 0.003),
            (0.80, 0.29, 0.015),
            (0.74, 0.38, 0.03),
            stem_radius_mm=(1.6, 2.4),
        ),
        _t2(
            "egyptian-orange",
            "Egyptian orange",
            (86.6, 3.5, 2.1),
            (77.9, 1.2, 1.5),
            (1.111, 0.028, 0.005),
            (0.74, 0.33, 0.025),
            (0.70, 0.40, 0.05),
            stem_radius_mm=(1.6, 2.4),
        ),
        Variety(
            name="pomegranate",
            title="Pomegranate",
            # 003 §3: caliper De 8.91 ± 0.85 cm, Dp 7.89 ± 0.88 cm (96 fruits); ρ = 0.886.
            de_mm=(89.1, 8.5, 8.5),
            dp_mm=(78.9, 8.8, 8.8),
            rho=(0.886, 0.04, 0.04),
            spread_is_sd=True,
            albedo_rgb=(0.40, 0.045, 0.035),
            albedo_alt_rgb=(0.50, 0.17, 0.07),
            alt_fraction=0.3,
            peel_bump=0.03,
            specular=0.30,
            shininess=55.0,
            albedo_ir=0.62,
            stem_radius_mm=(2.0, 3.0),
            stem_length_mm=(6.0, 16.0),
            # Narrow lanceolate leaves, 3–7 cm × 1–2 cm.
            leaf_length_mm=(35.0, 70.0),
            leaf_width_mm=(11.0, 20.0),
            leaf_shape=(0.75, 1.0),
            leaf_rgb=(0.045, 0.12, 0.022),
            leaf_back_rgb=(0.11, 0.19, 0.05),
            source="003 §3 caliper statistics (mean ± SD)",
        ),
        Variety(
            name="apple",
            title="Apple",
            de_mm=(75.0, 3.5, 3.5),
            dp_mm=(67.5, 4.0, 4.0),
            rho=(0.90, 0.03, 0.03),
            spread_is_sd=True,
            albedo_rgb=(0.42, 0.035, 0.03),
            albedo_alt_rgb=(0.48, 0.46, 0.09),
            alt_fraction=0.35,
            peel_bump=0.03,
            specular=0.30,
            shininess=60.0,
            albedo_ir=0.68,
            stem_radius_mm=(1.1, 1.7),
            stem_length_mm=(15.0, 30.0),
            leaf_length_mm=(50.0, 95.0),
            leaf_width_mm=(30.0, 50.0),
            leaf_shape=(0.55, 0.7),
            leaf_rgb=(0.040, 0.11, 0.025),
            leaf_back_rgb=(0.13, 0.19, 0.09),
            source="typical dessert apple (not in the seeds): De 70–80 mm, Dp ≈ 0.9·De",
        ),
    )
}
"""Variety presets by name."""


def get_variety(name: str) -> Variety:
    """A variety preset by name."""
    try:
        return VARIETIES[name]
    except (KeyError, TypeError):
        raise InputError("variety", f"one of {sorted(VARIETIES)}", repr(name)) from None


def _split_normal(rng: np.random.Generator, spec: tuple[float, float, float], *, sd: bool) -> float:
    mean, plus, minus = spec
    if sd:
        z = float(rng.normal())
        value = mean + z * (plus if z > 0 else minus)
        return float(np.clip(value, mean - 2.5 * minus, mean + 2.5 * plus))
    # Two half-normals with σ = range/2, each side drawn with probability ∝ its σ, so that the
    # density is continuous at the mean.
    s_up, s_dn = plus / 2.0, minus / 2.0
    total = s_up + s_dn
    if total <= 0:
        return mean
    if rng.random() < s_up / total:
        value = mean + abs(rng.normal()) * s_up
    else:
        value = mean - abs(rng.normal()) * s_dn
    return float(np.clip(value, mean - minus, mean + plus))


def draw_diameters_mm(variety: Variety, rng: np.random.Generator) -> tuple[float, float]:
    """``(Dp, De)`` in mm drawn for one fruit of ``variety`` (see the module docstring)."""
    de = _split_normal(rng, variety.de_mm, sd=variety.spread_is_sd)
    rho = _split_normal(rng, variety.rho, sd=variety.spread_is_sd)
    mean, plus, minus = variety.dp_mm
    k = 2.5 if variety.spread_is_sd else 1.0
    dp = float(np.clip(rho * de, mean - k * minus, mean + k * plus))
    return dp, de
