"""Relative luminance of linear Rec.709 RGB: the one set of weights the package uses."""

#: Rec.709 / sRGB relative luminance, Y = 0.2126 R + 0.7152 G + 0.0722 B (docs/conventions.md).
LUMA = (0.2126, 0.7152, 0.0722)
