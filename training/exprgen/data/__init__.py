"""The human expression data sets: research images read from ../shared/data, decoded once into var/data."""
