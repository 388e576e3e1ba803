"""The ground station's browser view (viser): the view (`view`), its scene
(`scene`), its panel (`panel`) and the commands of its buttons (`control`)."""
