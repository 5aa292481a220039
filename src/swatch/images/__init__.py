"""Image files: the package of swatch's image codecs and photo loading.

Each module does one job:

* :mod:`swatch.images.decode`: any image file → its samples or float32 ``H×W×C``
  (:func:`~swatch.images.decode.read_image`, :func:`~swatch.images.decode.read_samples`);
* :mod:`swatch.images.png`: 16-bit PNGs (Pillow's gap) and PNGs written strip by strip;
* :mod:`swatch.images.encode`: images → PNG/JPEG/TIFF data for the writers of
  :mod:`swatch.outputs`;
* :mod:`swatch.images.photo`: a photo → the linear ``[1, 3, H, W]`` tensor of the pipeline.

The colour maths (sRGB curves, the network's log encoding) live in :mod:`swatch.color`. The
names below are re-exported for callers that import them from the package.
"""

from swatch.images.decode import (
    IMAGE_SUFFIXES,
    MAX_SIDE,
    ImageInfo,
    apply_orientation,
    read_image,
    read_image_with_info,
    read_samples,
)
from swatch.images.encode import encode_image, image_format, image_levels
from swatch.images.photo import PhotoRows, load_photo, open_photo
from swatch.images.png import PNG_LEVEL, PngStripWriter, decode_png16, encode_png16

__all__ = [
    "IMAGE_SUFFIXES",
    "MAX_SIDE",
    "PNG_LEVEL",
    "ImageInfo",
    "PhotoRows",
    "PngStripWriter",
    "apply_orientation",
    "decode_png16",
    "encode_image",
    "encode_png16",
    "image_format",
    "image_levels",
    "load_photo",
    "open_photo",
    "read_image",
    "read_image_with_info",
    "read_samples",
]
