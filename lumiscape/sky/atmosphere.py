"""Single-scattering clear sky on a spherical Earth (paper §2.2 (3), §5 eq. 5).

Model and constants from Nishita, Sirai, Tadamura & Nakamae (1993), "Display of the Earth
taking into account atmospheric scattering", SIGGRAPH 93 (the paper's reference 5, used by
its reference 3, Tadamura et al. 1993), with these values:

- ground radius 6360 km, top of the atmosphere 6420 km;
- air molecules (Rayleigh) with scale height 8.0 km, aerosols (Mie) with 1.2 km;
- Rayleigh scattering coefficient from the refractive index n = 1.0003, the number density
  N = 2.545e25 m^-3 and the King correction for depolarisation 0.035 (gives 5.80, 13.56 and
  33.1 x 1e-6 m^-1 at 680, 550 and 440 nm); no absorption by air;
- aerosol scattering 2.0e-5 m^-1 at every wavelength, extinction = scattering / 0.9;
- Cornette-Shanks phase function with g = 0.76 for aerosols, Rayleigh phase function for air;
- extraterrestrial band irradiances (ASTM G-173) E0 = 158.9, 184.8, 186.4 W/m^2 for the
  600-700, 500-600, 400-500 nm bands at 1 au, scaled by 1 / r_AU^2.

Frames: directions are world-frame unit vectors (z up). Radiances are W m^-2 sr^-1 per band
("channel" r, g, b); irradiances W m^-2 per band.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from lumiscape.errors import InputError, require_range

GROUND_RADIUS_M = 6360e3
TOP_RADIUS_M = 6420e3
ATMOSPHERE_HEIGHT_M = TOP_RADIUS_M - GROUND_RADIUS_M


def rayleigh_scattering(wavelength_m, n=1.0003, number_density=2.545e25, depolarisation=0.035):
    """Sea-level Rayleigh scattering coefficient (m^-1) with the King correction.

    beta = 8 pi^3 (n^2 - 1)^2 / (3 N lambda^4) * (6 + 3 p) / (6 - 7 p)  (Penndorf 1957).
    """
    lam = np.asarray(wavelength_m, dtype=float)
    king = (6.0 + 3.0 * depolarisation) / (6.0 - 7.0 * depolarisation)
    return 8.0 * np.pi ** 3 * (n * n - 1.0) ** 2 / (3.0 * number_density * lam ** 4) * king


def rayleigh_phase(mu):
    """Rayleigh phase function (sr^-1): 3/(16 pi) (1 + mu^2); mu = cos(scattering angle)."""
    return 3.0 / (16.0 * np.pi) * (1.0 + mu * mu)


def cornette_shanks_phase(mu, g):
    """Cornette-Shanks (1992) phase function (sr^-1) with asymmetry g."""
    return (3.0 / (8.0 * np.pi) * (1.0 - g * g) * (1.0 + mu * mu)
            / ((2.0 + g * g) * (1.0 + g * g - 2.0 * g * mu) ** 1.5))


@dataclass(frozen=True)
class AtmosphereParameters:
    """Constants of the single-scattering atmosphere (the module docstring gives their sources); all overridable.

    wavelengths_nm: the three wavelengths standing for r, g, b.
    band_irradiance_Wm2: extraterrestrial irradiance of each band at 1 au.
    aerosol_scattering: sea-level Mie scattering coefficient, m^-1 (2e-5 = clear).
    """

    wavelengths_nm: tuple = (680.0, 550.0, 440.0)
    band_irradiance_Wm2: tuple = (158.9, 184.8, 186.4)
    aerosol_scattering: float = 2.0e-5
    aerosol_single_scattering_albedo: float = 0.9
    aerosol_asymmetry: float = 0.76
    rayleigh_scale_height_m: float = 8000.0
    aerosol_scale_height_m: float = 1200.0

    def __post_init__(self):
        if len(self.wavelengths_nm) != 3 or len(self.band_irradiance_Wm2) != 3:
            raise InputError("atmosphere.wavelengths_nm and band_irradiance_Wm2: need three values (r, g, b)")
        for w in self.wavelengths_nm:
            require_range("atmosphere.wavelengths_nm", w, 300.0, 1100.0)
        for e in self.band_irradiance_Wm2:
            require_range("atmosphere.band_irradiance_Wm2", e, 0.0, 2000.0)
        require_range("atmosphere.aerosol_scattering", self.aerosol_scattering, 0.0, 1e-3)
        require_range("atmosphere.aerosol_single_scattering_albedo", self.aerosol_single_scattering_albedo, 1e-3, 1.0)
        require_range("atmosphere.aerosol_asymmetry", self.aerosol_asymmetry, -0.99, 0.99)
        require_range("atmosphere.rayleigh_scale_height_m", self.rayleigh_scale_height_m, 100.0, 50000.0)
        require_range("atmosphere.aerosol_scale_height_m", self.aerosol_scale_height_m, 10.0, 50000.0)

    @property
    def beta_rayleigh(self) -> np.ndarray:
        return rayleigh_scattering(np.asarray(self.wavelengths_nm) * 1e-9)

    @property
    def beta_mie(self) -> np.ndarray:
        return np.full(3, float(self.aerosol_scattering))

    @property
    def beta_mie_extinction(self) -> np.ndarray:
        return self.beta_mie / self.aerosol_single_scattering_albedo


def _horizon_mu(r):
    """Cosine of the zenith angle of the geometric horizon seen from radius r (<= 0)."""
    return -np.sqrt(np.maximum(0.0, 1.0 - (GROUND_RADIUS_M / r) ** 2))


def _distance_to_top(r, mu):
    return -r * mu + np.sqrt(np.maximum(0.0, r * r * (mu * mu - 1.0) + TOP_RADIUS_M ** 2))


class OpticalDepthTable:
    """Column densities (m, density-weighted path length) from altitude h to the top of the
    atmosphere along a direction of zenith cosine mu, for air and aerosol, double precision.

    Parametrisation (after Bruneton & Neyret 2008): x = sqrt(h / H_atm) and
    y = sqrt((mu - mu_h) / (1 - mu_h)), mu_h the horizon cosine at h, so that samples crowd
    toward the ground and the horizon. Rays below the horizon hit the ground: depth = inf.
    """

    def __init__(self, params: AtmosphereParameters, n_h=64, n_mu=256, n_steps=128):
        self.params = params
        x = np.linspace(0.0, 1.0, n_h)
        y = np.linspace(0.0, 1.0, n_mu)
        h = ATMOSPHERE_HEIGHT_M * x ** 2
        r = GROUND_RADIUS_M + h
        mu_h = _horizon_mu(r)
        mu = mu_h[:, None] + (1.0 - mu_h[:, None]) * y[None, :] ** 2
        length = _distance_to_top(r[:, None], mu)
        # s = length * t^2 crowds samples near the start, where the density is highest.
        t_mid = (np.arange(n_steps) + 0.5) / n_steps
        s = length[..., None] * t_mid ** 2
        ds = length[..., None] * 2.0 * t_mid / n_steps
        rr = r[:, None, None]
        radius = np.sqrt(rr * rr + s * s + 2.0 * rr * mu[..., None] * s)
        alt = np.maximum(radius - GROUND_RADIUS_M, 0.0)
        self.air = (np.exp(-alt / params.rayleigh_scale_height_m) * ds).sum(-1)
        self.aerosol = (np.exp(-alt / params.aerosol_scale_height_m) * ds).sum(-1)
        self.n_h, self.n_mu = n_h, n_mu
        self._flat = (self.air.ravel(), self.aerosol.ravel())

    def lookup(self, altitude_m, mu):
        """Column densities (air, aerosol) in m for arrays of altitude (m) and zenith cosine.

        Returns inf where the ray hits the ground (the Earth's shadow).
        """
        h, mu = np.broadcast_arrays(np.clip(np.asarray(altitude_m, dtype=float), 0.0, ATMOSPHERE_HEIGHT_M),
                                    np.asarray(mu, dtype=float))
        r = GROUND_RADIUS_M + h
        mu_h = _horizon_mu(r)
        ground = mu < mu_h
        fx = np.sqrt(h / ATMOSPHERE_HEIGHT_M) * (self.n_h - 1)
        fy = np.sqrt(np.clip((mu - mu_h) / (1.0 - mu_h), 0.0, 1.0)) * (self.n_mu - 1)
        # (fx, fy >= 0: truncation is the floor; flat one-dimensional takes are what make this
        # fast: it runs for every sample of every view ray)
        ix = np.minimum(fx.astype(np.intp), self.n_h - 2)
        iy = np.minimum(fy.astype(np.intp), self.n_mu - 2)
        tx, ty = fx - ix, fy - iy
        w00, w10, w01, w11 = (1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty
        i00 = ix * self.n_mu + iy
        i10, i01 = i00 + self.n_mu, i00 + 1
        i11 = i10 + 1
        out = []
        for flat in self._flat:
            v = w00 * flat.take(i00) + w10 * flat.take(i10) + w01 * flat.take(i01) + w11 * flat.take(i11)
            out.append(np.where(ground, np.inf, v))
        return out[0], out[1]


@lru_cache(maxsize=8)
def optical_depth_table(params: AtmosphereParameters) -> OpticalDepthTable:
    """The optical-depth table for `params`, built once and shared (it does not depend on the sun)."""
    return OpticalDepthTable(params)


@dataclass
class SingleScatteringSky:
    """Clear sky radiance by single scattering of sunlight (paper §2.2 (3)).

    sun_direction: world unit vector toward the sun; distance_au scales the sun's irradiance;
    observer_altitude_m: the site's elevation (the observer sits on the ground there).
    """

    sun_direction: np.ndarray
    distance_au: float = 1.0
    observer_altitude_m: float = 0.0
    params: AtmosphereParameters = field(default_factory=AtmosphereParameters)
    view_samples: int = 64
    depth_table: OpticalDepthTable | None = None

    def __post_init__(self):
        self.sun_direction = np.asarray(self.sun_direction, dtype=float)
        self.sun_direction = self.sun_direction / np.linalg.norm(self.sun_direction)
        if self.depth_table is None:
            self.depth_table = optical_depth_table(self.params)
        self.observer_altitude_m = float(np.clip(self.observer_altitude_m, 0.0, ATMOSPHERE_HEIGHT_M - 1.0))

    @property
    def extraterrestrial(self) -> np.ndarray:
        """Band irradiances above the atmosphere, W/m^2, at today's Earth-Sun distance."""
        return np.asarray(self.params.band_irradiance_Wm2, dtype=float) / self.distance_au ** 2

    def _extinction(self, air, aerosol):
        """Transmittance exp(-tau) per channel; 0 where the path meets the ground (inf depth),
        also with a coefficient of 0 (no aerosol), where inf * 0 would give NaN."""
        p = self.params
        air, aerosol = np.asarray(air, float), np.asarray(aerosol, float)
        shadow = np.isinf(air) | np.isinf(aerosol)
        air, aerosol = np.where(shadow, 0.0, air), np.where(shadow, 0.0, aerosol)
        beta = np.array([p.beta_rayleigh, p.beta_mie_extinction], dtype=float)  # (2, 3) per m
        t = np.exp(-(np.stack([air, aerosol], axis=-1) @ beta))
        t[shadow] = 0.0
        return t

    def direct_normal(self) -> np.ndarray:
        """Direct normal spectral irradiance at the ground, eq. 5: I'_DS = E0 exp(-t), W/m^2."""
        air, aerosol = self.depth_table.lookup(self.observer_altitude_m, self.sun_direction[2])
        return self.extraterrestrial * self._extinction(air, aerosol)

    def radiance(self, directions, chunk=8192) -> np.ndarray:
        """Sky radiance (n, 3) in W m^-2 sr^-1 toward world directions (n, 3).

        Directions below the observer's geometric horizon see the ground: radiance 0 (the
        ground is an occluder, not part of the sky). The view ray is integrated to the top
        of the atmosphere with `view_samples` points crowded toward the observer (where the
        density is highest) and the optical depth to the observer accumulated along it.
        """
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        out = np.zeros((d.shape[0], 3))
        for start in range(0, d.shape[0], chunk):
            out[start:start + chunk] = self._radiance_chunk(d[start:start + chunk])
        return out

    def _radiance_chunk(self, d):
        p = self.params
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        r0 = GROUND_RADIUS_M + self.observer_altitude_m
        mu_v = d[:, 2]
        above = mu_v >= _horizon_mu(r0)
        length = _distance_to_top(r0, mu_v)
        n = self.view_samples
        t_mid = (np.arange(n) + 0.5) / n
        s = length[:, None] * t_mid ** 2
        ds = length[:, None] * 2.0 * t_mid / n
        radius = np.sqrt(r0 * r0 + s * s + 2.0 * r0 * mu_v[:, None] * s)
        alt = radius - GROUND_RADIUS_M
        rho_air = np.exp(-alt / p.rayleigh_scale_height_m)
        rho_aer = np.exp(-alt / p.aerosol_scale_height_m)
        # Optical depth from the observer to each sample: cumulative midpoint sums.
        cum_air = np.cumsum(rho_air * ds, axis=1) - 0.5 * rho_air * ds
        cum_aer = np.cumsum(rho_aer * ds, axis=1) - 0.5 * rho_aer * ds
        # Sun zenith cosine at each sample: (P . s) / |P|, P = r0 z + s d.
        sun = self.sun_direction
        mu_s = (r0 * sun[2] + s * (d @ sun)[:, None]) / radius
        sun_air, sun_aer = self.depth_table.lookup(alt, mu_s)
        transmit = self._extinction(cum_air + sun_air, cum_aer + sun_aer)  # (n, k, 3)
        cos_gamma = d @ sun
        phase_r = rayleigh_phase(cos_gamma)[:, None]
        phase_m = cornette_shanks_phase(cos_gamma, p.aerosol_asymmetry)[:, None]
        weight_r = np.einsum("nk,nkc->nc", rho_air * ds, transmit)
        weight_m = np.einsum("nk,nkc->nc", rho_aer * ds, transmit)
        radiance = p.beta_rayleigh * phase_r * weight_r + p.beta_mie * phase_m * weight_m
        radiance *= self.extraterrestrial
        radiance[~above] = 0.0
        return radiance


#: Rows (zenith angles) and columns (azimuths) of `SkyRadianceTable` unless a render's
#: ``sky_table`` says otherwise (`box.parallelepiped.BoxSettings`).
SKY_TABLE_SIZE = 129


class SkyRadianceTable:
    """Radiance of one sky model tabulated once per sun position (so that a render costs one radiance table per sun).

    Grid over view zenith angle Z and azimuth relative to the sun's azimuth, dphi in [0, pi]
    (the sky is symmetric about the sun's vertical plane): Z = pi/2 (1 - (1 - x)^2) crowds
    rows toward the horizon, dphi = pi y^2 crowds columns toward the sun's azimuth. Queries
    interpolate bilinearly in (x, y). Below the horizon the radiance is 0.
    """

    def __init__(self, model, sun_direction, n_zenith=SKY_TABLE_SIZE, n_azimuth=SKY_TABLE_SIZE):
        self.sun_direction = np.asarray(sun_direction, dtype=float)
        self.sun_azimuth = np.arctan2(self.sun_direction[0], self.sun_direction[1])
        x = np.linspace(0.0, 1.0, n_zenith)
        y = np.linspace(0.0, 1.0, n_azimuth)
        zen = 0.5 * np.pi * (1.0 - (1.0 - x) ** 2)
        zen[-1] = 0.5 * np.pi - 1e-7  # just above the horizon: the row stays in the sky
        dphi = np.pi * y ** 2
        az = self.sun_azimuth + dphi
        Z, A = np.meshgrid(zen, az, indexing="ij")
        dirs = np.stack([np.sin(Z) * np.sin(A), np.sin(Z) * np.cos(A), np.cos(Z)], axis=-1)
        self.values = model.radiance(dirs.reshape(-1, 3)).reshape(n_zenith, n_azimuth, 3)
        self.n_zenith, self.n_azimuth = n_zenith, n_azimuth

    def radiance(self, directions) -> np.ndarray:
        """Interpolated radiance (n, 3), W m^-2 sr^-1, for world directions (n, 3)."""
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        zen = np.arccos(np.clip(d[:, 2], -1.0, 1.0))
        az = np.arctan2(d[:, 0], d[:, 1])
        dphi = np.abs((az - self.sun_azimuth + np.pi) % (2 * np.pi) - np.pi)
        fx = (1.0 - np.sqrt(np.clip(1.0 - zen / (0.5 * np.pi), 0.0, 1.0))) * (self.n_zenith - 1)
        fy = np.sqrt(np.clip(dphi / np.pi, 0.0, 1.0)) * (self.n_azimuth - 1)
        ix = np.clip(np.floor(fx).astype(int), 0, self.n_zenith - 2)
        iy = np.clip(np.floor(fy).astype(int), 0, self.n_azimuth - 2)
        tx, ty = (fx - ix)[:, None], (fy - iy)[:, None]
        v = self.values
        out = ((1 - tx) * (1 - ty) * v[ix, iy] + tx * (1 - ty) * v[ix + 1, iy]
               + (1 - tx) * ty * v[ix, iy + 1] + tx * ty * v[ix + 1, iy + 1])
        out[d[:, 2] < 0.0] = 0.0
        return out
