"""``gazeintent convert-darknet``: darknet cfg + weights → ONNX
(:func:`gazeintent.adapters.detection.darknet.convert_darknet`)."""

from __future__ import annotations

import argparse
import sys

from gazeintent.adapters.detection.darknet import DarknetError, convert_darknet
from gazeintent.apps.cli_args import existing_file, output_file, yolo_input_size


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent convert-darknet``."""
    parser.description = (
        "Convert a darknet YOLO (v2 region / v3 / v4 yolo layers) cfg + weights into ONNX that onnxruntime and "
        "OpenCV 5 DNN run. Batch norm is folded into the convolutions; the head description (anchors, masks, "
        "classes) is stored as ONNX metadata for the decoder."
    )
    parser.add_argument("cfg", type=existing_file, help="darknet .cfg file")
    parser.add_argument("weights", type=existing_file, help="darknet .weights file (must match the cfg)")
    parser.add_argument("-o", "--output", type=output_file, required=True, help="ONNX file to write")
    parser.add_argument("--input-size", type=yolo_input_size, default=None,
                        help="square network input size (default: the cfg's width/height)")
    parser.add_argument("--names", type=existing_file, default=None, help="class names file (one per line, e.g. coco.names)")


def main(args: argparse.Namespace) -> int:
    """Run ``gazeintent convert-darknet``."""
    try:
        out = convert_darknet(args.cfg, args.weights, args.output, input_size=args.input_size, names=args.names)
    except (DarknetError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0
