"""The cloud decision service: predictions in, robot instructions out. Never imports edge."""
