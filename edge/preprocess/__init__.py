"""Pre-processing of the edge (DESIGN.md section 6): pure numpy / OpenCV functions, no torch.

- ``projection``: P1 eq. (9), P2 eq. (7)-(8), camera -> world.
- ``fitting``: fit those projections from 3D joints and their pixels; held-out errors.
- ``crop``: P1's person crop (alpha = 2, d_h, zero padding) and resize.
- ``skeleton``: NTU-style skeleton normalisation into [3, N_s, 25, M].
- ``draw``: the skeleton drawn on the RGB frame for P2's safety model, [3, 3, 180, 320].
- ``clips``: model inputs from a frame history and the sampler's indices.

Images are (H, W, 3) uint8 in RGB order, as ``edge.images.decode_rgb`` gives them.
"""
