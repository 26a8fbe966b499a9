#!/usr/bin/env python3
"""Draws a zoned garden (CONTRACT.md "Gardens") and a planned path over it, for the README.

    zoned_picture.py GARDEN.geojson PATH.csv OUT.png [--px-per-m 40]

Zones green, passages tan, no-go areas orange, obstacles, walls and the dock dark
grey; the path blue where the blade turns and red where it does not (the
transits); the start a black dot. PATH.csv is `tankerino plan --path-out`'s
`x,y,blade`, or a mission's `state/truth-path.csv`. Needs Pillow (bench/requirements.txt).
"""
import argparse, csv, json, math

from PIL import Image, ImageDraw

COLOURS = {"zone": (190, 225, 160), "passage": (225, 205, 160), "no_go": (245, 170, 90),
           "obstacle": (90, 90, 90), "wall": (60, 60, 60), "dock": (40, 40, 40)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("garden"); ap.add_argument("path"); ap.add_argument("out")
    ap.add_argument("--px-per-m", type=float, default=40.0)
    a = ap.parse_args()
    feats = json.load(open(a.garden))["features"]
    xs, ys = [], []

    def walk(c):
        if isinstance(c[0], (int, float)):
            xs.append(c[0]); ys.append(c[1])
        else:
            for k in c:
                walk(k)
    for f in feats:
        walk(f["geometry"]["coordinates"])
    x0, y0, x1, y1 = min(xs) - 0.5, min(ys) - 0.5, max(xs) + 0.5, max(ys) + 0.5
    s = a.px_per_m
    w, h = int(math.ceil((x1 - x0) * s)), int(math.ceil((y1 - y0) * s))
    px = lambda p: ((p[0] - x0) * s, h - (p[1] - y0) * s)
    img = Image.new("RGB", (w, h), (250, 250, 250))
    d = ImageDraw.Draw(img)
    for kind in ["zone", "passage", "no_go", "obstacle", "wall", "dock"]:
        for f in feats:
            p, g = f["properties"], f["geometry"]
            if p.get("kind") != kind:
                continue
            colour = COLOURS[kind]
            if g["type"] == "Polygon":
                d.polygon([px(q) for q in g["coordinates"][0]], fill=colour)
                for hole in g["coordinates"][1:]:
                    d.polygon([px(q) for q in hole], fill=(250, 250, 250))
            elif g["type"] == "LineString":
                d.line([px(q) for q in g["coordinates"]], fill=colour, width=max(1, int(0.10 * s)))
            elif g["type"] == "Point" and kind == "dock":
                cx, cy = g["coordinates"]; t = math.radians(p.get("heading_deg", 0.0))
                corners = [(-0.2, -0.15), (0.2, -0.15), (0.2, 0.15), (-0.2, 0.15)]
                d.polygon([px((cx + u * math.cos(t) - v * math.sin(t), cy + u * math.sin(t) + v * math.cos(t)))
                           for u, v in corners], fill=colour)
    # Columns by name: a plan's x,y,blade or a mission's true path
    # (state/truth-path.csv: sim_ms,x,y,theta,blade).
    head, *rows = list(csv.reader(open(a.path)))
    col = {name: i for i, name in enumerate(head)}
    xi, yi, bi = col.get("x", 0), col.get("y", 1), col.get("blade")
    pts = [(float(r[xi]), float(r[yi]), int(float(r[bi])) if bi is not None and bi < len(r) else 1)
           for r in rows if len(r) > max(xi, yi)]
    for (ax, ay, blade), (bx, by, _) in zip(pts, pts[1:]):
        d.line([px((ax, ay)), px((bx, by))], fill=(40, 90, 200) if blade else (220, 40, 40),
               width=2 if blade else 3)
    if pts:
        cx, cy = px(pts[0][:2]); d.ellipse([cx - 5, cy - 5, cx + 5, cy + 5], fill=(0, 0, 0))
    img.save(a.out)


if __name__ == "__main__":
    main()
