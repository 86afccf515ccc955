"""Plans made on the model, flown on vehicles that differ from it: dragaware.experiments.model_mismatch."""

from dragaware.experiments.model_mismatch import main

if __name__ == "__main__":
    main()
