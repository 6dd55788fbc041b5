# Command-line tools. Each catches m23::Error, prints one clear line and exits non-zero.
