"""The split rule: by recording, from a hash of its id, so adding recordings never moves an old one."""

from __future__ import annotations

import hashlib

from aerofdi.config import SplitParams

HOLDOUT_FOLDER = "holdout"


def split_of(recording_id: str, split: SplitParams) -> str:
    """train, val, test or holdout; recordings in a `holdout/` folder are always holdout."""
    if recording_id.split("/")[0] == HOLDOUT_FOLDER:
        return "holdout"
    digest = hashlib.sha256(f"{split.salt}:{recording_id}".encode()).digest()
    u = int.from_bytes(digest[:8], "big") / 2**64
    for name, share in (("holdout", split.holdout), ("test", split.test), ("val", split.val)):
        if u < share:
            return name
        u -= share
    return "train"
