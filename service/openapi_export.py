"""Write the service's OpenAPI document: ``python -m service.openapi_export openapi/openapi.json``.

The document is made from an app built with default settings (no environment), so it does not
depend on how the machine running the export is configured.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["openapi_document", "openapi_text"]


def openapi_document() -> dict[str, Any]:
    """The OpenAPI document of ``create_app`` with default settings."""
    from .app import create_app
    from .settings import Settings

    # model_construct: defaults only, the environment is not read.
    return create_app(Settings.model_construct()).openapi()


def openapi_text() -> str:
    """The document as committed: indented, keys in a stable order, trailing newline."""
    return json.dumps(openapi_document(), indent=2, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write the document to the path given (``-`` or nothing: standard output)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    text = openapi_text()
    if not argv or argv[0] == "-":
        sys.stdout.write(text)
    else:
        Path(argv[0]).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
