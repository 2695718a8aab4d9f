"""The per-taxel error model of the tactile fingertip (paper IV-A), as a pure function.

Each taxel i has four characteristics, drawn once per taxel from the paper's ranges
(``map_taxel_parameter_draws``; a draw u in [0, 1) maps to low + u (high - low)):
  theta_i  activation threshold [N]   (paper 0.1-0.5 N)
  h_i      hysteresis offset [N]      (paper 0.0-0.2 N)
  e_i      force error [N], signed    (paper 0.1-0.5 N; the sign is drawn too, +-1 evenly)
  sigma_i  noise standard deviation [N] (paper 0.01-0.03 N)
and one update of the readings, from the ideal force f_i >= 0 on the taxel, its calibration
mismatch m_i in [0, 1] (partial / off-axis contact, taxel_forces.load_mismatch), the
hysteresis memory r_i (state), a standard normal draw z_i and the time step dt, is

  1. force error      x_i = f_i + sign(e_i) m_i min(f_i, |e_i|)
                      (a bias of up to |e_i| while the taxel is loaded, growing with the
                      mismatch; never below 0 and vanishing with the load)
  2. threshold        a_i = [x_i >= theta_i];  x_i <- a_i x_i        (the jump of theta_i)
  3. hysteresis       r_i <- max(0, r_i - h_i dt / T)   (linear decay over T, the
                      ``hysteresis_decay_time``: the whole offset is gone T after release)
                      y_i = max(x_i, r_i);  r_i' = max(r_i, min(h_i, x_i))
                      (on release the taxel keeps reading up to h_i, decaying to 0)
  4. noise            y_i <- max(0, y_i + sigma_i z_i) where y_i > 0  (a taxel that reads
                      nothing, below its threshold, stays at exactly 0)
  5. saturation       y_i <- min(y_i, S)   (S = 20 N, the calibrated range; S may be given
                      per taxel, e.g. lower on a faulty fingertip)
  6. unresponsive     y_i <- 0, r_i' <- 0 where taxel i is dead (``unresponsive``, given):
                      it reads nothing whatever the load, and keeps no hysteresis

Each step can be switched off (``ErrorModelSettings``): off, step 1 keeps x_i = f_i, step 2
activates every loaded taxel (x_i > 0), step 3 keeps r_i = 0, steps 4 and 5 do nothing; with all
off, y_i = f_i exactly. Step 6 applies only with a mask of dead taxels.

Faults of a whole fingertip, after the taxels' model (the paper's failures, V: "the raw
measurement was saturated at a certain level despite the torque applied by the finger
joint"): ``saturate_finger_totals`` clips a fingertip's total reading at a level L_k [N],
scaling its taxels so that they sum to L_k (its centre of pressure and normal kept);
``unresponsive_taxels`` picks the dead taxels of step 6 from uniform draws.

What a reading tells, from the readings and the calibration alone (``touching_taxels``,
``saturated_taxels``):
  touching    y_i >= min(theta_i, S) (y_i > 0 with the threshold off; theta_i alone with
              saturation off): a fresh load reads at least theta_i (step 2), or S if
              clipped (step 5), so a reading below both is a residual of step 3 (a phantom,
              left on release) and is no contact. A residual above its taxel's threshold
              (h_i > theta_i: with the paper's ranges 1 taxel in 16, for at most
              (1 - theta_i / h_i) T <= T / 2 after the release) cannot be told from a load; nor,
              noise aside, a residual within a few sigma_i of theta_i.
  saturated   y_i >= S (with saturation on): step 5 clipped the reading, whose load is
              then unknown beyond S. A fingertip whose total reading
              ``saturate_finger_totals`` clipped is saturated the same way: its total is a
              lower bound of its load.
"""

import dataclasses as dc

import numpy as np

# Rows of the uniform draws per taxel: threshold, hysteresis, force-error magnitude,
# force-error sign, noise level.
NUM_DRAWS_PER_TAXEL = 5


@dc.dataclass(frozen=True)
class TaxelErrorParameters:
    """Per-taxel error characteristics, arrays of one shape (e.g. (fingers, taxels)) [N]."""

    threshold: np.ndarray
    hysteresis: np.ndarray
    force_error: np.ndarray  # signed
    noise_std: np.ndarray


@dc.dataclass(frozen=True)
class ErrorModelSettings:
    """Which effects are on, the saturation level S [N] and the hysteresis decay time T [s].

    saturation_level: a number, or an array broadcastable to the readings' shape (a level per
    taxel; inf: that taxel does not saturate)."""

    threshold: bool = True
    hysteresis: bool = True
    force_error: bool = True
    noise: bool = True
    saturation: bool = True
    saturation_level: float | np.ndarray = 20.0
    hysteresis_decay_time: float = 1.0


def map_taxel_parameter_draws(draws, *, threshold_range, hysteresis_range, force_error_range,
                              noise_std_range) -> TaxelErrorParameters:
    """Maps uniform draws in [0, 1), shape (NUM_DRAWS_PER_TAXEL, ...), onto the ranges
    ([low, high] each [N]); row 3 gives the force error's sign (-1 below 0.5, else +1)."""
    u = np.asarray(draws, dtype=float)
    if u.shape[:1] != (NUM_DRAWS_PER_TAXEL,):
        raise ValueError(f"draws must have {NUM_DRAWS_PER_TAXEL} rows, got shape {u.shape}")
    u = np.clip(u, 0.0, 1.0)

    def scale(row, bounds):
        low, high = bounds
        return low + row * (high - low)

    sign = np.where(u[3] < 0.5, -1.0, 1.0)
    return TaxelErrorParameters(
        threshold=scale(u[0], threshold_range),
        hysteresis=scale(u[1], hysteresis_range),
        force_error=sign * scale(u[2], force_error_range),
        noise_std=scale(u[4], noise_std_range))


def apply_error_model(ideal_forces, mismatch, residual, parameters: TaxelErrorParameters,
                      noise_draws, dt: float, settings: ErrorModelSettings, unresponsive=None):
    """One sensor update (see the module docstring for the equations).

    ideal_forces: f >= 0 [N]; mismatch: m in [0, 1]; residual: the hysteresis memory r [N];
    noise_draws: standard normal z; all of one shape, like the parameters' arrays.
    dt: time since the previous update [s]. unresponsive: None, or bool of that shape, the
    dead taxels (step 6). Returns (readings y [N], new residual r' [N]).
    """
    f = np.maximum(np.asarray(ideal_forces, dtype=float), 0.0)
    x = f
    if settings.force_error:
        e = parameters.force_error
        x = f + np.sign(e) * np.clip(mismatch, 0.0, 1.0) * np.minimum(f, np.abs(e))
    if settings.threshold:
        x = np.where(x >= parameters.threshold, x, 0.0)
    else:
        x = np.where(x > 0.0, x, 0.0)
    if settings.hysteresis:
        h = parameters.hysteresis
        decay = h * (dt / settings.hysteresis_decay_time)
        r = np.maximum(np.asarray(residual, dtype=float) - decay, 0.0)
        y = np.maximum(x, r)
        new_residual = np.maximum(r, np.minimum(h, x))
    else:
        y = x
        new_residual = np.zeros_like(x)
    if settings.noise:
        y = np.where(y > 0.0, np.maximum(y + parameters.noise_std * noise_draws, 0.0), 0.0)
    if settings.saturation:
        y = np.minimum(y, settings.saturation_level)
    if unresponsive is not None:
        dead = np.asarray(unresponsive, dtype=bool)
        y = np.where(dead, 0.0, y)
        new_residual = np.where(dead, 0.0, new_residual)
    return y, new_residual


def touching_taxels(readings, parameters: TaxelErrorParameters,
                    settings: ErrorModelSettings) -> np.ndarray:
    """Which taxels sense a contact (bool, the readings' shape): a reading y [N] at least the
    least a load can read, the taxel's activation threshold (or the saturation level S, if
    lower: a clipped load reads S); any reading > 0 with the threshold off. A hysteresis
    residual below that (a phantom reading after the release) is no contact."""
    y = np.asarray(readings, dtype=float)
    if not settings.threshold:
        return y > 0.0
    least = parameters.threshold
    if settings.saturation:
        least = np.minimum(least, settings.saturation_level)
    return (y > 0.0) & (y >= least)


def saturated_taxels(readings, settings: ErrorModelSettings) -> np.ndarray:
    """Which taxels read at the saturation level S (bool, the readings' shape): their reading
    before saturation was at least S, and saturation clipped it to S. None with saturation
    off."""
    y = np.asarray(readings, dtype=float)
    if settings.saturation:
        return y >= settings.saturation_level
    return np.zeros(y.shape, dtype=bool)


def finger_biases(draws, bias_range) -> np.ndarray:
    """Each fingertip's signed reading bias [N] from uniform draws (2, k): row 0 the
    magnitude, low + u (high - low) of bias_range [low, high] [N]; row 1 the sign (-1
    below 0.5, else +1)."""
    u = np.clip(np.asarray(draws, dtype=float), 0.0, 1.0)
    low, high = bias_range
    return np.where(u[1] < 0.5, -1.0, 1.0) * (low + u[0] * (high - low))


def offset_finger_readings(readings, offsets, loaded, saturation_level=None) -> np.ndarray:
    """A per-fingertip error on top of the taxels' own (the paper's simulated "tactile
    sensing noise" of 0.5 N, section IV-B): each loaded fingertip's readings (k, N) [N]
    are scaled so that their sum moves by offsets (k,) [N], never below 0 (a bias of
    -1 N on a 0.5 N load reads 0); a taxel stays at most saturation_level [N] if given.
    Fingertips not loaded (k,) bool are left as they are (their hysteresis phantoms get
    no bias)."""
    y = np.asarray(readings, dtype=float)
    total = y.sum(axis=1)
    target = np.maximum(total + np.asarray(offsets, dtype=float), 0.0)
    scale = np.where(np.asarray(loaded) & (total > 0), target / np.where(total > 0, total, 1.0),
                     1.0)
    y = y * scale[:, None]
    if saturation_level is not None:
        y = np.minimum(y, saturation_level)
    return y


def unresponsive_taxels(draws, counts) -> np.ndarray:
    """The dead taxels (bool (k, N)) from uniform draws (k, N): in row k, the counts[k] taxels
    of the lowest draws (ties by taxel index), so that a fingertip has exactly counts[k]
    (k,) dead taxels, a different set for other draws."""
    u = np.asarray(draws, dtype=float)
    counts = np.asarray(counts, dtype=int)
    if u.ndim != 2 or counts.shape != u.shape[:1]:
        raise ValueError(f"draws must be (k, N) and counts (k,), got shapes {u.shape} and "
                         f"{counts.shape}")
    if np.any(counts < 0) or np.any(counts > u.shape[1]):
        raise ValueError(f"counts must be in [0, {u.shape[1]}], got {counts.tolist()}")
    ranks = np.argsort(np.argsort(u, axis=1, kind="stable"), axis=1, kind="stable")
    return ranks < counts[:, None]


def saturate_finger_totals(readings, levels) -> tuple[np.ndarray, np.ndarray]:
    """Clips each fingertip's total reading at its level: the readings (k, N) [N] of a
    fingertip whose sum exceeds levels[k] [N] ((k,), > 0; inf: none) are scaled to sum to
    it, keeping their proportions (and so its centre of pressure and normal). Returns
    (readings, saturated (k,) bool): saturated where the sum was at least the level, the
    total then a lower bound of the fingertip's load."""
    y = np.asarray(readings, dtype=float)
    levels = np.asarray(levels, dtype=float)
    total = y.sum(axis=1)
    saturated = total >= levels
    scale = np.where(saturated & (total > 0), levels / np.where(total > 0, total, 1.0), 1.0)
    return y * scale[:, None], saturated
