"""File formats: subject and gains files, bags, configuration."""
