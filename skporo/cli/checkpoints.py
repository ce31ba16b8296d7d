"""The checkpoint directories of the study commands (``--checkpoint DIR``, ``--resume
DIR``): checked before any solve, with a manifest naming the command and its parameters,
so that a resumed study is the one that was started (docs/failure.md)."""

from __future__ import annotations

from pathlib import Path


def checkpoint_dir(args, command, params):
    """``(directory, resume)`` from ``--checkpoint`` / ``--resume`` (validated), or
    ``(None, False)``. A new checkpoint directory must not hold a checkpointed study
    already; a resumed one must hold one of this ``command`` with equal ``params``
    (the mms study compares its own parameters,
    :func:`skporo.studies.verification.read_manifest`)."""
    from ..io import check_output_dir
    from ..studies.verification import MANIFEST, read_manifest

    ck, res = getattr(args, "checkpoint", None), getattr(args, "resume", None)
    if res is not None:
        if ck is not None and Path(ck).resolve() != Path(res).resolve():
            raise ValueError("--resume DIR keeps checkpointing in DIR; do not give a "
                             "different --checkpoint")
        d = Path(res)
        if not d.is_dir():
            raise ValueError(f"--resume {str(d)!r}: no such directory")
        check_output_dir(d, "--resume")
        man = read_manifest(d)
        if man.get("command", "mms") != command:
            raise ValueError(f"--resume {str(d)!r} holds a {man.get('command')!r} study, "
                             f"not {command!r}")
        if params is not None:
            for k, v in params.items():
                if man.get("params", {}).get(k) != v:
                    raise ValueError(f"--resume: the study in {str(d)!r} was started with "
                                     f"{k} = {man['params'].get(k)!r}, not {v!r}; repeat "
                                     "its options")
        return d, True
    if ck is None:
        return None, False
    d = Path(ck)
    check_output_dir(d, "--checkpoint")
    if d.is_dir() and ((d / MANIFEST).exists() or any(d.glob("*.npz"))):
        raise ValueError(f"--checkpoint {str(d)!r} already holds a checkpointed study: "
                         "continue it with --resume DIR, or choose an empty directory")
    return d, False


def write_study_manifest(d, command, params, complete):
    """Record in the checkpoint directory ``d`` (created) the study ``command``, its
    ``params`` and whether it is ``complete``
    (:func:`skporo.studies.verification.write_manifest`)."""
    from ..studies.verification import write_manifest

    d.mkdir(parents=True, exist_ok=True)
    write_manifest(d, {"command": command, "params": params, "complete": complete})
