"""What people and machines read: the standard streams and progress bars, text tables and maps,
csv/tsv/json, reports and summaries, and pictures (``output.pictures``, matplotlib only when
drawing). Nothing here computes a result; it shows what the core computed."""
