#!/usr/bin/env python3
"""Independent golden values for engine::igso3 and engine::schedule.

Computed with mpmath at 50 digits, straight from the paper's formulas (no code
shared with the Rust implementation). Run: python3 golden.py > golden.txt
The literals in engine/tests/golden.rs are copied from golden.txt.
"""
import mpmath as mp

mp.mp.dps = 50

def f(omega, eps2, lmax=4000):
    """IGSO(3) angle density of paper eq. 1, series summed to lmax terms."""
    omega = mp.mpf(omega); eps2 = mp.mpf(eps2)
    s = mp.mpf(0)
    for l in range(lmax):
        term = (2*l + 1) * mp.e**(-l*(l + 1)*eps2) * mp.sin((l + mp.mpf(1)/2)*omega) / mp.sin(omega/2)
        s += term
        if l > 10 and abs((2*l + 1)**2 * mp.e**(-l*(l + 1)*eps2)) < mp.mpf(10)**-40:
            break
    return (1 - mp.cos(omega)) / mp.pi * s

print("# igso3 density f(omega; eps2)")
for eps2 in ["0.01", "0.1", "0.5", "1.0", "2.0"]:
    for omega in ["0.05", "0.3", "1.0", "2.0", "3.0"]:
        print(f"f {eps2} {omega} {mp.nstr(f(omega, eps2), 17)}")

print("# linear schedule alpha_bar(t): beta linear from start to end over T")
def alpha_bar(t, start, end, T):
    start = mp.mpf(start); end = mp.mpf(end)
    p = mp.mpf(1)
    for s in range(1, t + 1):
        beta = start + (end - start) * (s - 1) / (T - 1)
        p *= (1 - beta)
    return p
for (start, end, T) in [("1e-4", "0.02", 1000), ("0.002", "0.4", 50), ("3e-5", "0.02", 1000)]:
    for t in [1, 2, 10, T // 2, T]:
        print(f"abar {start} {end} {T} {t} {mp.nstr(alpha_bar(t, start, end, T), 17)}")
