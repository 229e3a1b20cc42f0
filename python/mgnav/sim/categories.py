"""The one list of object categories (a category id is its index) and the room types scenes are made of."""

from __future__ import annotations

from mgnav.errors import InvalidInputError

CATEGORIES: tuple[str, ...] = (
    "bed",
    "sofa",
    "chair",
    "table",
    "plant",
    "tv",
    "toilet",
    "sink",
    "bookshelf",
    "cabinet",
    "lamp",
    "desk",
    "armchair",
    "nightstand",
    "wardrobe",
    "refrigerator",
    "stove",
    "bathtub",
    "dresser",
    "coffee_table",
    "counter",
    "painting",
    "trash_can",
    "washing_machine",
    "stool",
)

ROOM_TYPES: tuple[str, ...] = (
    "living_room",
    "bedroom",
    "kitchen",
    "bathroom",
    "dining_room",
    "office",
    "corridor",
)

_INDEX = {name: i for i, name in enumerate(CATEGORIES)}


def category_id(name: str) -> int:
    """Index of `name` in CATEGORIES; InvalidInputError for an unknown name."""
    try:
        return _INDEX[name]
    except KeyError:
        raise InvalidInputError(f"unknown object category {name!r}; expected one of {', '.join(CATEGORIES)}") from None


def category_name(index: int) -> str:
    if not 0 <= int(index) < len(CATEGORIES):
        raise InvalidInputError(f"category id {index} is out of range [0, {len(CATEGORIES)})")
    return CATEGORIES[int(index)]
