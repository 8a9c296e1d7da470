"""Which images AffordanceNet can take, from their size alone (torch-free, so that a command refuses one before
loading the network).

The network resizes every image as torchvision's ``GeneralizedRCNNTransform`` does (shorter side to ``min_size``,
longer side at most ``max_size``) and computes on a stride-16 feature map; an image whose shorter side would
come out under one feature cell (an empty array, or an extreme aspect such as 10000x10) has nothing to compute on.
"""

from __future__ import annotations

MIN_NETWORK_SIDE = 16  # px after the network's resize: one cell of its stride-16 feature map
TRAINING_SIZE_WH = (640, 480)  # every training image is a 640x480 scene-camera render (model card)


class ImageSizeError(ValueError):
    """An image the network cannot take; the message names its size and the fix."""


def network_input_size(height: int, width: int, min_size: int, max_size: int) -> tuple[int, int, float]:
    """``(height, width, scale)`` of the image the network computes on, as its transform resizes (pixels).

    torchvision's ``GeneralizedRCNNTransform`` (eval): scale = min(min_size / shorter side, max_size / longer
    side), bilinear, output size floor(side * scale); the network then pads to a multiple of 32 and maps boxes
    and masks back to the input's pixels.
    """
    scale = min(min_size / min(height, width), max_size / max(height, width))
    return int(height * scale), int(width * scale), float(scale)


def check_image_size(height: int, width: int, min_size: int, max_size: int) -> None:
    """`ImageSizeError` for an empty image, or one whose shorter side the network's resize would leave under
    ``MIN_NETWORK_SIDE`` px."""
    if height < 1 or width < 1:
        raise ImageSizeError(f"the image is {width}x{height} pixels, empty; pass an image with pixels in it")
    net_h, net_w, _ = network_input_size(height, width, min_size, max_size)
    if min(net_h, net_w) < MIN_NETWORK_SIDE:
        raise ImageSizeError(f"{width}x{height} is too elongated: the network would compute on {net_w}x{net_h} "
                             f"(longer side at most {max_size}), under {MIN_NETWORK_SIDE} px; crop it closer to the "
                             "4:3 of the training images")
