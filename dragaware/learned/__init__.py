"""Learning the tracking penalty: sampling keyframes, collecting labelled flights, datasets."""
