"""Frequency responses of style-offset filters on the 30 fps grid: gain at 1-15 Hz, the share of
white per-frame jitter's power and of its jerk power (third difference) that passes, and the
delay at 2 Hz. The one-pole cascades are StreamSettings(smooth_s, smooth_stages); the binomial
FIRs StreamSettings(smooth_fir).

    .venv/bin/python docs/eval/experiments/filter_response.py
"""
import numpy as np

FS = 30.0
W = np.linspace(1e-4, np.pi, 20000)  # rad per grid frame
Z = np.exp(1j * W)


def cascade(tau: float, stages: int) -> np.ndarray:
    a = 1 - np.exp(-1 / (FS * tau))
    return (a / (1 - (1 - a) / Z)) ** stages


def binomial(n: int) -> np.ndarray:
    taps = np.ones(1)
    for _ in range(n):
        taps = np.convolve(taps, (0.5, 0.5))
    return sum(t * Z ** (-k) for k, t in enumerate(taps))


def main() -> None:
    jerk = (2 * np.sin(W / 2)) ** 6  # |1 - e^{-jw}|^6: the third difference's power gain
    filters = {"cascade 2 x 0.05 s (default)": cascade(0.05, 2), "cascade 1 x 0.05 s": cascade(0.05, 1),
               "cascade 2 x 0.025 s": cascade(0.025, 2), "cascade 1 x 0.1 s": cascade(0.1, 1),
               "binomial FIR 1": binomial(1), "binomial FIR 2": binomial(2), "binomial FIR 3": binomial(3),
               "binomial FIR 4": binomial(4)}
    i2 = np.argmin(abs(W - 2 * np.pi * 2 / FS))
    for name, h in filters.items():
        gains = " ".join(f"{f:g}Hz {abs(h[np.argmin(abs(W - 2 * np.pi * f / FS))]):.3f}" for f in (1, 2, 3, 5, 10, 14.99))
        white = np.trapezoid(abs(h) ** 2, W) / np.pi
        jp = np.trapezoid(abs(h) ** 2 * jerk, W) / np.trapezoid(jerk, W)
        delay = -np.unwrap(np.angle(h))[i2] / W[i2] / FS * 1000
        print(f"{name:30s} gain {gains} | white power {white:.3f} | jerk power {jp:.4f} | delay at 2 Hz {delay:.0f} ms")


if __name__ == "__main__":
    main()
