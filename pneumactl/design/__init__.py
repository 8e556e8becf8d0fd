"""Design calculators: hopper (ch. IV §3), oscillator (ch. IV A1), impedance (ch. III A2), valve fit (ch. II A1)."""
