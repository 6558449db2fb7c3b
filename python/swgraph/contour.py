"""SplineRefine's contour output (a flat list of numbers) as curves of B-spline edges."""
import numpy as np


def decode(values):
    """[{"hole": bool, "edges": [{"knots": array (n + 4), "controls": array (n, 2)}, ...]}, ...]"""
    v = [float(x) for x in values]
    curves, i = [], 1
    for _ in range(int(v[0]) if v else 0):
        hole, count = bool(v[i]), int(v[i + 1])
        i += 2
        edges = []
        for _ in range(count):
            n = int(v[i])
            knots = np.array(v[i + 1:i + 5 + n])
            controls = np.array(v[i + 5 + n:i + 5 + 3 * n]).reshape(n, 2)
            i += 5 + 3 * n
            edges.append({"knots": knots, "controls": controls})
        curves.append({"hole": hole, "edges": edges})
    return curves
