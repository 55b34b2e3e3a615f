"""Stage 3, the receiving parallelepiped (paper §3): its elements, their coefficients, eq. 1 and
the sun's visible fraction, and the illumination that joins sun, sky and box."""
