"""Learning node: ConstructData and Learn with scikit-learn; recognition service."""
