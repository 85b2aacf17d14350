"""Beyond the paper: the free-swimming fish (model S1), pure Python and numpy (no rclpy)."""
