#!/usr/bin/env python3
"""Writes the benchmark's own gardens, of the kinds the shared ones are not:
an L-shaped lawn with a slanted bed and two trees, a U-shaped lawn whose arms
a 0.6 m corridor joins, and an irregular plot with a pond and a shed.

    make_gardens.py OUT_DIR

Each garden is NAME.json (the vector geometry coverage_eval.py scores
against, in the shared gardens' format) and NAME.png with NAME.yaml, its
10 cm raster drawn as the shared ones are (Pillow's polygon fill, white
lawn, obstacles and everything outside the perimeter black: the same
pixels as the shared rasters for the shared gardens' geometry).
"""
import json, math, os, sys

from PIL import Image, ImageDraw

RES = 0.1


def circle(cx, cy, r, n=24):
    return [(cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n)) for k in range(n)]


GARDENS = {
    "l_shape_14x12": dict(
        width_m=14.0, height_m=12.0,
        perimeter=[(0, 0), (14, 0), (14, 5), (6, 5), (6, 12), (0, 12)],
        obstacles=[[(8.0, 1.2), (11.5, 2.0), (11.0, 3.4), (7.6, 2.6)], circle(2.5, 8.5, 0.45), circle(3.5, 3.0, 0.3)],
        start=(0.3, 0.3), note="an L-shaped lawn, a slanted bed, two trees"),
    "u_corridor_16x10": dict(
        width_m=16.0, height_m=10.0,
        perimeter=[(0, 0), (16, 0), (16, 10), (11, 10), (11, 3.6), (5, 3.6), (5, 10), (0, 10)],
        obstacles=[[(5.0, 2.0), (11.0, 2.0), (11.0, 3.0), (5.0, 3.0)], circle(2.5, 7.0, 0.5), circle(13.5, 6.0, 0.35)],
        start=(0.3, 0.3), note="two arms joined by a 0.6 m corridor along the bottom between a bed and the house"),
    "irregular_18x14": dict(
        width_m=18.0, height_m=14.0,
        perimeter=[(0.5, 0.2), (9.0, 0.0), (17.5, 1.5), (18.0, 9.0), (14.0, 13.8), (6.0, 14.0), (0.0, 10.5), (1.2, 5.0)],
        obstacles=[[(11.0, 8.0), (12.6, 7.4), (13.8, 8.6), (13.2, 10.2), (11.4, 10.4), (10.6, 9.2)],
                   [(4.0, 3.0), (6.0, 3.0), (6.0, 4.5), (4.0, 4.5)], circle(8.0, 11.0, 0.4), circle(15.0, 4.0, 0.6)],
        start=(2.0, 2.0), note="an irregular plot, a pond, a shed, two trees"),
}


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    for name, g in GARDENS.items():
        wpx, hpx = int(round(g["width_m"] / RES)), int(round(g["height_m"] / RES))
        img = Image.new("L", (wpx, hpx), 0)
        d = ImageDraw.Draw(img)
        px = lambda pts: [(x / RES, hpx - y / RES) for x, y in pts]
        d.polygon(px(g["perimeter"]), fill=255)
        for o in g["obstacles"]:
            d.polygon(px(o), fill=0)
        img.save(os.path.join(out, name + ".png"))
        with open(os.path.join(out, name + ".yaml"), "w") as f:
            f.write(f"image: {name}.png\nresolution: {RES}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
        gd = dict(name=name, width_m=g["width_m"], height_m=g["height_m"], resolution_m=RES,
                  perimeter=[list(p) for p in g["perimeter"]], obstacles=[[list(p) for p in o] for o in g["obstacles"]],
                  start=list(g["start"]), note=g["note"])
        with open(os.path.join(out, name + ".json"), "w") as f:
            json.dump(gd, f)


if __name__ == "__main__":
    main()
