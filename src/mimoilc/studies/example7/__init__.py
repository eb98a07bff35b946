"""The source's 2x2 numerical example: the plant with a hidden unstable zero and its study."""

from mimoilc.studies.example7.model import (
    K1,
    K2,
    PUBLISHED_CUTOFF,
    example7_plant,
    example7_reference,
)

__all__ = ["K1", "K2", "PUBLISHED_CUTOFF", "example7_plant", "example7_reference"]
