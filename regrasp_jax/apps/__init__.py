"""What users run: the command line, pictures, reports."""
