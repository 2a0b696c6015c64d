"""The paper's experiment on a generated dataset: BEV data, training, scoring, reports."""
