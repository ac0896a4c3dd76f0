"""The 80 COCO class names in the order every COCO-trained YOLO uses (class id = index).

The canonical spelling is the one of the COCO 2017 annotations (and of ultralytics exports).
Darknet's ``coco.names`` spells eight classes differently (``motorbike``, ``aeroplane``, ``sofa``,
…); :data:`DARKNET_ALIASES` maps them, so a class filter may use either spelling.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["COCO_NAMES", "DARKNET_ALIASES", "class_id_of", "resolve_class_filter"]

COCO_NAMES: tuple[str, ...] = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella",
    "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite",
    "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle",
    "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange",
    "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch", "potted plant",
    "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone",
    "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors",
    "teddy bear", "hair drier", "toothbrush",
)  # fmt: skip

# darknet coco.names spelling -> COCO 2017 spelling
DARKNET_ALIASES: dict[str, str] = {
    "motorbike": "motorcycle",
    "aeroplane": "airplane",
    "sofa": "couch",
    "pottedplant": "potted plant",
    "diningtable": "dining table",
    "tvmonitor": "tv",
    "hair dryer": "hair drier",
}

_INDEX = {n: i for i, n in enumerate(COCO_NAMES)}


def class_id_of(name: str, names: tuple[str, ...] = COCO_NAMES) -> int:
    """The class id of ``name`` in ``names`` (darknet spellings accepted); ValueError if unknown."""
    key = name.strip().lower()
    if names is COCO_NAMES:
        key = DARKNET_ALIASES.get(key, key)
        if key in _INDEX:
            return _INDEX[key]
    else:
        lowered = [n.lower() for n in names]
        for candidate in (key, DARKNET_ALIASES.get(key, key)):
            if candidate in lowered:
                return lowered.index(candidate)
    raise ValueError(f"unknown class name {name!r}; known classes: {', '.join(names)}")


def resolve_class_filter(
    classes: Iterable[str | int] | None, names: tuple[str, ...] = COCO_NAMES
) -> frozenset[int] | None:
    """Turn a class filter given as names and/or ids into a set of ids (None = keep all).

    Raises ValueError for an unknown name, an id outside ``names`` or an empty filter (which
    would silently drop every detection).
    """
    if classes is None:
        return None
    if isinstance(classes, (str, int)):
        classes = [classes]
    ids: set[int] = set()
    for c in classes:
        if isinstance(c, bool):
            raise ValueError(f"class filter entries must be names or ids, got {c!r}")
        if isinstance(c, int):
            if not 0 <= c < len(names):
                raise ValueError(f"class id {c} outside 0..{len(names) - 1}")
            ids.add(c)
        elif isinstance(c, str):
            ids.add(class_id_of(c, names))
        else:
            raise ValueError(f"class filter entries must be names or ids, got {c!r}")
    if not ids:
        raise ValueError("empty class filter: it would drop every detection (use None to keep all)")
    return frozenset(ids)
