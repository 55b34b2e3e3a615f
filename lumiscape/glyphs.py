"""A 3 x 5 bitmap font for the labels of maps and season sheets (no font files needed)."""
from __future__ import annotations

FONT = {
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111", "3": "111001111001111",
    "4": "101101111001001", "5": "111100111001111", "6": "111100111101111", "7": "111001001001001",
    "8": "111101111101111", "9": "111101111001111", ".": "000000000000010", " ": "000000000000000",
    "-": "000000111000000", ":": "000010000010000", "=": "000111000111000", "A": "010101111101101",
    "L": "100100100100111", "T": "111010010010010", "P": "110101110100100", "B": "110101110101110",
    "C": "011100100100011", "D": "110101101101110", "S": "011100010001110", "H": "101101111101101",
    "X": "101101010101101", "K": "101101110101101",
}


def draw_text(image, x, y, text, colour=(1.0, 1.0, 1.0), scale=2):
    """Draw `text` (case-insensitive) into an image (H, W) or (H, W, 3) at pixel (x, y), top-left."""
    for ch in text.upper():
        bits = FONT.get(ch, FONT[" "])
        for k, b in enumerate(bits):
            if b == "1":
                r, c = divmod(k, 3)
                image[y + r * scale:y + (r + 1) * scale, x + c * scale:x + (c + 1) * scale] = colour
        x += 4 * scale
