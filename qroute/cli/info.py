"""``qroute info``: which model this is."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from qroute.cli.app import app, examples, streams
from qroute.cli.options import ModelOption, ReportFormat, model_path, report_format_option


@app.command(epilog=examples("qroute info", "qroute info --model site.npz --format json | jq .goals"))
def info(
    model: Optional[Path] = ModelOption,
    fmt: ReportFormat = report_format_option(),
) -> None:
    """Say which model this is: its layout, goals, options and how well it learned."""
    from qroute.model.trained import open_model
    from qroute.output.info import describe, info_lines

    out = streams()
    path = model_path(model)
    with open_model(path) as trained:  # checks the metadata and hashes, reads no Q-values
        described = describe(trained, path)
    if fmt is ReportFormat.json:
        from qroute.output import formats

        formats.write_json(out.out, described)
    else:
        from qroute.output.text import escape_text

        out.out.writelines(escape_text(line) + "\n" for line in info_lines(described))  # model strings are untrusted
