"""Published models under STATE/models: the hand-off from the learner to inference.

    model-000007.onnx    the model
    model-000007.json    its manifest: version, step, size, sha256, parity
    current.json         a copy of the newest manifest

Each file is written beside its final name, fsynced, and renamed over it, so a reader sees either
the old file or the new one, never half of one — also after a kill -9 or a power cut. The
manifest is written after its model; a model without one is not published. The size and sha256
in the manifest let inference refuse a model that was truncated or altered afterwards."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from daemon.errors import VegbotError

KEEP = 5  # published models kept on disk (the newest); older ones are deleted


class ModelRefused(VegbotError):
    """A model file that must not be served: missing, truncated, altered or unloadable."""


@dataclass(frozen=True)
class Manifest:
    version: int
    step: int
    file: str
    bytes: int
    sha256: str
    parity: float  # max |ONNX Runtime - torch| on the probe batch at export


def write_atomic(path: Path, data: bytes) -> None:
    """Write beside `path`, fsync, rename over it. On any failure (a full disk) the temporary
    file is removed and the old `path` is untouched."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def remove_stale_temporaries(folder: Path) -> None:
    """Half-written files of a process that was killed mid-write (they never replaced anything)."""
    for p in Path(folder).glob(".*.tmp*"):
        p.unlink(missing_ok=True)


class ModelStore:
    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def model_path(self, version: int) -> Path:
        return self.root / f"model-{version:06d}.onnx"

    @staticmethod
    def describe(version: int, step: int, model: bytes, parity: float) -> Manifest:
        return Manifest(version, step, f"model-{version:06d}.onnx", len(model),
                        hashlib.sha256(model).hexdigest(), parity)

    def publish(self, manifest: Manifest, model: bytes) -> Manifest:
        path = self.root / manifest.file
        write_atomic(path, model)
        text = json.dumps(asdict(manifest), indent=1).encode()
        write_atomic(path.with_suffix(".json"), text)
        write_atomic(self.root / "current.json", text)
        self._prune()
        return manifest

    def current(self) -> Manifest | None:
        """The newest published manifest, or None before the first export."""
        return self._read_manifest(self.root / "current.json", missing_ok=True)

    def manifest(self, version: int) -> Manifest:
        m = self._read_manifest(self.model_path(version).with_suffix(".json"), missing_ok=False)
        assert m is not None
        return m

    def read_model(self, manifest: Manifest) -> bytes:
        """The model's bytes, checked against its manifest."""
        path = self.root / manifest.file
        try:
            data = path.read_bytes()
        except OSError as e:
            raise ModelRefused(f"{path}: cannot read model: {e.strerror}") from None
        return self.check(manifest, data)

    def check(self, manifest: Manifest, data: bytes) -> bytes:
        """`data` if it is the model `manifest` describes (size and sha256), else ModelRefused."""
        path = self.root / manifest.file
        if len(data) != manifest.bytes:
            raise ModelRefused(
                f"{path}: {len(data)} bytes, manifest says {manifest.bytes} (truncated?)"
            )
        if hashlib.sha256(data).hexdigest() != manifest.sha256:
            raise ModelRefused(f"{path}: sha256 differs from its manifest (altered or corrupt)")
        return data

    def _read_manifest(self, path: Path, missing_ok: bool) -> Manifest | None:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return Manifest(**data)
        except FileNotFoundError:
            if missing_ok:
                return None
            raise ModelRefused(f"{path}: no manifest (model not published)") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, TypeError) as e:
            raise ModelRefused(f"{path}: unreadable manifest: {e}") from None

    def _prune(self) -> None:
        """Keep the newest KEEP models (by version, whatever the gaps between them)."""
        versions = []
        for p in self.root.glob("model-*.onnx"):
            try:
                versions.append((int(p.stem.split("-")[1]), p))
            except (IndexError, ValueError):
                continue
        for _, p in sorted(versions)[:-KEEP]:
            p.unlink(missing_ok=True)
            p.with_suffix(".json").unlink(missing_ok=True)
