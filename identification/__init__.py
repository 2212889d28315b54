"""identification: fitting jaxaero models to measured data by gradient descent."""
