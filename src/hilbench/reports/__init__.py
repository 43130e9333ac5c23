"""What a run leaves behind: results.json, junit.xml (and later report.html)."""
